"""Model kinds defined in the sweep configuration (e.g. ``kind = "linear"``)."""
