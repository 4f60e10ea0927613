"""Launch tools of the CAN stack: run a compose graph as local processes (compose_launcher)."""
