namespace ahrs::core {}
