"""The rosbridge v2 gateway: browsers and roslibpy clients reach the bus over a WebSocket
(``server``), each connection a ``session`` speaking the protocol's ``messages``."""
