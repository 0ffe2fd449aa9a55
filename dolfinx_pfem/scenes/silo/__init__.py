"""The silo scene: `driver` fills, settles and discharges the silo (`run`); `report` reads a run's files back
into the discharge results; `figures` draws them."""
