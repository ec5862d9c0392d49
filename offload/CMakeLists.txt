# offload: messages, channels, roles, runtimes (client-server core issue)
