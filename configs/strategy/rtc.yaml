# @package _global_
# Real-time chunking by inpainting: start each chunk from the previous chunk's tail.
strategies:
  rtc:
    _target_: vla.inference.strategies.InpaintingRTC
    h: 8
    overlap: 4
    rho: 6.0
    delay: 0
