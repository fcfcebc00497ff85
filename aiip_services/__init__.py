"""AIIP: application-independent image processing (pure core plus thin services)."""
