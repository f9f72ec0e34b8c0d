# Simulation of the paper's Fig. 2b: three dogs keep five sheep out of a zone centred on
# their goal, with the dog-sheep collision rows (dog_control_with_col).  The paper prints
# no coordinates; this layout follows its description (see fig2a_3v3.yaml).
# herding_sim --scenario config/fig2b_3v5_collisions.yaml --controller distributed --out fig2b
name: fig2b_3v5_collisions
k_s: 0.3
k_g: 1.0
k_d: 0.08
r_s: 0.15
goal: [0.0, 0.0]
zones: [[0.0, 0.0, 0.3]]
pens: []
arena: null              # the paper's simulations run on an open plane
sheep: [[-1.4, 0.6], [-1.2, 0.8], [-1.55, 0.85], [-1.3, 0.35], [-1.6, 0.45]]
dogs: [[0.9, 1.2], [-0.4, -1.4], [1.3, -0.5]]
duration: 20.0
p1: auto
p2: auto
gamma: 5.0
collision: true
controller: paper
control_rate: 50.0
seed: 0
