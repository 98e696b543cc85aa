# owned by the module's author; see README
