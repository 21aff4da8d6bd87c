# @package _global_
# The protocol's fixed sweep (issue #13, ../shared/docs/benchmark-protocol.md): h in {2, 4, 8, 16}.
strategies:
  fixed_h2:
    _target_: vla.inference.strategies.FixedChunk
    h: 2
  fixed_h4:
    _target_: vla.inference.strategies.FixedChunk
    h: 4
  fixed_h8:
    _target_: vla.inference.strategies.FixedChunk
    h: 8
  fixed_h16:
    _target_: vla.inference.strategies.FixedChunk
    h: 16
