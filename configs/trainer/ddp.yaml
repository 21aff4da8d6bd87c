defaults:
  - default
accelerator: auto
devices: -1
strategy: ddp
sync_batchnorm: false
