# Serve a policy over a websocket in openpi's protocol (vla.deploy.server):
#   python scripts/serve.py ckpt_path=<last.ckpt or pretrained dir> [port=8000] [api_key=...] [strategy=fixed]
# then, from any client: openpi_client.websocket_client_policy.WebsocketClientPolicy(host, port).infer(obs)
defaults:
  - _self_
  - paths: default
  - strategy: aac        # the strategy group each connection runs in mode=strategy
  - hydra: default

task_name: serve
ckpt_path: ???           # a vla .ckpt (read with weights_only=True) or a pretrained directory
allow_remote_code: false   # true lets a model folder's own Python run (transformers trust_remote_code): only on the command line, never from a file
host: 127.0.0.1          # 0.0.0.0 exposes it to the network: set api_key then
port: 8000
api_key: null            # clients must send `Authorization: Api-Key <key>`
mode: strategy           # strategy: the actions the strategy executes; chunk: the model's chunk [H, D]; sample: N chunks per row for a client's strategies (vla.deploy.remote)
strategy_name: null      # which of `strategies` (default: the group's first)
max_sessions: 16
idle_timeout_s: 60       # a session with no request served for this long is closed (refused frames do not count)
max_request_bytes: 1048576
workers: 1               # inference threads shared by the sessions
batching: true           # concurrent sessions' sampling calls share one forward pass (vla.deploy.batcher)
batch_window_ms: 2.0     # how long the first call of a batch waits for company
batch_rows: 64           # observations per forward pass at most
max_queue: 64            # requests waiting for inference, all sessions together; beyond: "server busy"
max_requests_per_s: 100  # per client address, all its connections together (token bucket); null: no limit
inference_deadline_s: 10 # a sampling call that runs longer fails its request and frees the inference thread
max_sample_chunks: 4096  # mode sample: rows x samples one request may ask for
device: cpu
torch_threads: 1
strategies: {}
weak_checkpoint: ${dirname:${ckpt_path}}/weak.ckpt   # BID's weak policy, next to the checkpoint

hydra:
  run:
    dir: ${paths.log_dir}/serve
