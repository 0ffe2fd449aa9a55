"""The mill scene: `driver` turns the drum with its charge (`run`, `validate`); `report` reduces the time series
to the steady revolution's means; `figures` draws the torques and the charge."""
