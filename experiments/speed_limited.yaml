# The speed-limited comparison (docs/practical.md): every dog capped at 2 m/s, whatever its
# controller asks (actuator saturation). The sheep start at k_G x distance-to-goal:
# 1.2-1.6 m/s (adversarial), 3.2-3.6 m/s (transit), 2.4-2.8 m/s (two-zones), so the cap is
# 0.56-1.67 x their initial speed.
dog_max_speed: 2.0
