# Joy layout of Jazzy's joy package `joy_node` (SDL2's joystick API, the device's own order)
# for the Logitech F710 with its back switch at X (XInput; the Linux xpad driver). This is the
# order config/teleop.yaml's button and axis numbers use. The switch at D (DirectInput) gives
# another device with another order, which no file here describes.
driver: joy_node
axes: 8
buttons: 11
button_index: {a: 0, b: 1, x: 2, y: 3, lb: 4, rb: 5, back: 6, start: 7, guide: 8, left_stick: 9, right_stick: 10}
axis_index: {left_x: 0, left_y: 1, lt: 2, right_x: 3, right_y: 4, rt: 5}
trigger_released: 1.0     # trigger axes: 1 released .. -1 pressed; sticks: left and up positive
dpad_axes: {x: 6, y: 7}   # the hat as two axes: left +1, up +1
dpad_buttons: {}
