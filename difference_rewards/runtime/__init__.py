"""Job plumbing apart from the science: running one job with resume and tracking
(``job``), full-state checkpoints (``checkpoints``), fault injection for the
resilience tests (``faults``) and progress bars (``progress``)."""
