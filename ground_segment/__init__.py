"""Ground segment: station, perception consumers, dashboard and reports."""
