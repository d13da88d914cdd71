namespace ahrs::hal {}
