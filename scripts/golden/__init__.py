"""Fixture generators for ipress's golden tests (dev-time only; never run by the tests)."""
