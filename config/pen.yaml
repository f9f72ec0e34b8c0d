# Keep-in scenario (the paper's Fig. 1b): two dogs keep three sheep inside a pen while the sheep's goal lies outside it.
name: pen
k_s: 0.3
k_g: 1.0
k_d: 0.08
r_s: 0.15
goal: [1.3, 0.1]
zones: []
pens: [[0.5, 0.0, 0.7]]
sheep: [[0.4, 0.2], [0.6, -0.1], [0.3, -0.2]]
dogs: [[1.3, 0.0], [0.5, 0.9]]
duration: 20.0
control_rate: 50.0
substeps: 10
p1: auto
p2: auto
gamma: 5.0
collision: true
dog_max_speed: 1.0
controller: practical
offset_distance: 0.06
arena: null               # the paper's plane: in hardware conditions this pen leaves the dogs
#                           0.1-0.2 m between pen and walls, and they collide (docs/arena.md)
