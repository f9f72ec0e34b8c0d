"""Controllers built on the core, each registered by name in ``registry.KINDS``.

A controller kind turns a ``ControlSpec`` (the numbers any controller needs) and
the problem size into a policy: ``policy(sheep_xy, dog_xy) -> ControlResult``.
The study, herding_sim and dog_controller look kinds up in the registry only, so
adding a controller touches its own module and one registry entry.
"""
