//! The TopoFormer network (filled in by the model work).
