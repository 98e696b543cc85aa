? [a]
: 1
Camera1.fx: 500
