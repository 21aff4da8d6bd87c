# robosuite with two 84 px cameras (front and wrist) besides the low-dim state: the vision benchmark's env.
defaults:
  - lift_lowdim
  - _self_
cameras: [agentview, robot0_eye_in_hand]
image_size: 84
