//! glTF export (filled in by the glTF work).
