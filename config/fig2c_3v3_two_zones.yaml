# Simulation of the paper's Fig. 2c: three dogs keep three sheep out of two protected zones,
# the goal inside the first.  The paper prints no coordinates; this layout follows its
# description: zone B lies beside the flock's way to zone A, so the dogs defend both at once.
# herding_sim --scenario config/fig2c_3v3_two_zones.yaml --controller distributed --out fig2c
name: fig2c_3v3_two_zones
k_s: 0.3
k_g: 1.0
k_d: 0.08
r_s: 0.15
goal: [0.0, 0.0]
zones: [[0.0, 0.0, 0.3], [0.8, -0.7, 0.25]]   # A (the goal's), B beside the flock's way
pens: []
arena: null              # the paper's simulations run on an open plane
sheep: [[1.6, -0.3], [1.8, -0.1], [1.7, -0.45]]
dogs: [[-0.8, 1.2], [0.3, -1.2], [2.2, -0.6]]
duration: 20.0
p1: auto
p2: auto
gamma: 5.0
collision: true
controller: paper
control_rate: 50.0
seed: 0
