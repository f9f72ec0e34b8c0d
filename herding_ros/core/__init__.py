"""The paper's science, no policy and no ROS: model, barriers, QP, codegen, unicycle, design."""
