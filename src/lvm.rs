//! LabVIEW Measurement (.lvm) files: writer and reader (being written).
