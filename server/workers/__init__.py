"""The worker processes: the typed messages, what runs in a worker, and the pool the server keeps of them."""
