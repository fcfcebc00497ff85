"""The service layer: what every image service and ground consumer does, in one place (docs/services.md)."""
