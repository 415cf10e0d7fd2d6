//! `loop --live`: the Foxglove WebSocket server (not built yet).
