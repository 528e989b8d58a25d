"""Small helpers with no domain knowledge: atomic file writes and JSON reading (io.py), process pools
(pools.py), torch thread counts (threads.py), an LRU (lru.py), quieting third-party logs (quiet.py).

May import: eagle_cli.errors only.
"""
