keyframes: {}
optimization: {}
densification: {}
seeding: {}
error_guided: {}
training: {}
output: {}
