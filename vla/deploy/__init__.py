"""Serving a policy to a robot: openpi's websocket wire protocol (msgpack with NumPy arrays), a server
that runs every inference strategy per connection, and a robot-side asynchronous runner."""
