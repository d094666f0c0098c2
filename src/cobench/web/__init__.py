"""Web interfaces: the UI pages and the rosbridge v2 gateway (``cobench.web.rosbridge``).

Nothing is imported here, so loading one part (the gateway, say) does not load the others.
"""
