name: camera
oracle: false
