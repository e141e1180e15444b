# Joy layout of Jazzy's joy package `game_controller_node` (SDL2's game-controller API: SDL's
# controller database puts every pad it knows in one order, 21 buttons and 6 axes) for the
# Logitech F710 with its back switch at X (XInput). Untested at D: SDL's database maps that
# device too, to the same order, if it knows it.
driver: game_controller_node
axes: 6
buttons: 21
button_index: {a: 0, b: 1, x: 2, y: 3, back: 4, guide: 5, start: 6, left_stick: 7, right_stick: 8, lb: 9, rb: 10}
axis_index: {left_x: 0, left_y: 1, right_x: 2, right_y: 3, lt: 4, rt: 5}
trigger_released: 0.0     # trigger axes: 0 released .. -1 pressed; sticks: left and up positive
dpad_axes: {}
dpad_buttons: {up: 11, down: 12, left: 13, right: 14}   # the d-pad as four buttons
