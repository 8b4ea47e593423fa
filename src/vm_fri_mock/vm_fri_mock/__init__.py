"""The hardware side of vm: FRI 1.x codec, KRC mock, FRI bridge, mobile-base mock."""
