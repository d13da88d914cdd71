namespace ahrs::drivers {}
