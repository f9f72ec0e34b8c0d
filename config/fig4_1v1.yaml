# Hardware experiment of the paper's Fig. 4: one dog keeps one sheep out of a zone centred on its goal.
name: fig4_1v1
k_s: 0.3
k_g: 1.0
k_d: 0.08
r_s: 0.15
goal: [0.5, 0.05]
zones: [[0.5, 0.05, 0.3]]
pens: []
sheep: [[1.9, 0.6]]
dogs: [[-0.8, -0.5]]
duration: 30.0
p1: auto
p2: auto
gamma: 5.0
collision: true
controller: practical
offset_distance: 0.06
# Hardware conditions (docs/hardware.md): every agent a Khepera IV, Vicon-like motion capture.
dog_mode: robot
sheep_mode: robot
dog_max_speed: 0.3        # m/s, the controller's cap on each dog (a lab's usual cap)
sheep_max_speed: 0.3      # m/s, the sheep robots are capped like the dogs
wheel_base: 0.1054        # m, Khepera IV
wheel_max_speed: 1.0      # m/s, Khepera IV wheel top speed
max_acceleration: 2.0     # m/s^2 per wheel (assumed)
robot_radius: 0.07        # m, Khepera IV body: no two bodies overlap, none passes a wall
dog_separation: auto      # dog-dog rows: 2 x (robot_radius + offset_distance) + the latency margin
arena: [-1.44, 2.43, -0.95, 1.08]   # the table; robots cannot leave it
mocap_rate: 100.0         # Hz
mocap_noise: 0.002        # m (std), pessimistic for Vicon
mocap_heading_noise: 0.01 # rad (std)
mocap_latency: 0.03       # s, camera to controller
mocap_drop: 0.02          # a robot misses 2 % of the frames
cmd_latency: 0.02         # s, controller to wheels
control_rate: 20.0        # Hz, the rate the paper's group drove its robots at
substeps: 5
seed: 0
