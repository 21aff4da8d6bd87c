# @package _global_
# Every strategy, paired on the same initial states.
defaults:
  - fixed
  - fixed_short
  - ensemble
  - ema
  - bid
  - aac
  - rtc
  - relative
