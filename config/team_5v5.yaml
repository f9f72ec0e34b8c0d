# Five dog robots against five sheep robots on the lab table, one dog_controller process per
# dog (controller: distributed).  Every agent a Khepera IV capped at 0.3 m/s, seen by motion
# capture with noise, latency and dropped frames, as in config/arena.yaml.  The dogs start on
# the far side of the zone from the flock.
# herding_sim --scenario config/team_5v5.yaml
# .venv/bin/python tools/team_table.py   (five processes, one of them killed mid-run)
name: team_5v5
k_s: 0.3
k_g: 1.0
k_d: 0.08
r_s: 0.15
goal: [0.5, 0.05]
zones: [[0.5, 0.05, 0.3]]
pens: []
sheep: [[2.0, 0.6], [2.2, 0.35], [1.95, 0.3], [2.15, 0.05], [1.9, -0.05]]
dogs: [[-1.1, 0.8], [-1.1, -0.7], [-1.2, 0.3], [-1.2, -0.3], [-1.3, 0.0]]   # behind the zone: they must cross it
duration: 30.0
p1: auto
p2: auto
gamma: 5.0
collision: true
controller: distributed
team_controller: practical
offset_distance: 0.06
dog_mode: robot
sheep_mode: robot
dog_max_speed: 0.3
sheep_max_speed: 0.3
wheel_base: 0.1054
wheel_max_speed: 1.0
max_acceleration: 2.0
robot_radius: 0.07
arena: [-1.44, 2.43, -0.95, 1.08]
mocap_rate: 100.0
mocap_noise: 0.002
mocap_heading_noise: 0.01
mocap_latency: 0.03
mocap_drop: 0.02
cmd_latency: 0.02
control_rate: 20.0
substeps: 5
seed: 0
