"""The column scene: `driver` collapses the column on its rough floor (`run`, `validate`); `figures` draws the
deposit, the runout and the deposit's pressure."""
