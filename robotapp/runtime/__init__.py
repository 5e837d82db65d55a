"""The runtime: config, composition (app), loops, motion governor, worker, events, systemd."""
