//! Pure UAV-ISAC world model.
