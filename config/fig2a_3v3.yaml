# Simulation of the paper's Fig. 2a: three dogs keep three sheep out of a zone centred on
# their goal.  The paper prints no coordinates; this layout follows its description: the
# paper's sheep gains, the zone at the origin and the goal at its centre (an adversarial
# flock), the sheep started close together, the dogs scattered over the area.
# herding_sim --scenario config/fig2a_3v3.yaml --controller distributed --out fig2a
name: fig2a_3v3
k_s: 0.3
k_g: 1.0
k_d: 0.08
r_s: 0.15
goal: [0.0, 0.0]
zones: [[0.0, 0.0, 0.3]]
pens: []
arena: null              # the paper's simulations run on an open plane
sheep: [[1.3, 0.75], [1.5, 0.55], [1.25, 0.45]]
dogs: [[-0.9, 1.1], [0.2, -1.3], [1.6, -0.6]]
duration: 20.0
p1: auto
p2: auto
gamma: 5.0
collision: false          # Fig. 2b is the one with collision rows
controller: paper
control_rate: 50.0
seed: 0
