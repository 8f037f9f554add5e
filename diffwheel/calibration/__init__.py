"""Calibration: measured wheel tests read once (`_data`), soil parameters fitted to them
(`_fit`; what a fit is asked, its model, statistics and report in `_fit_inputs`,
`_fit_model`, `_fit_stats`, `_fit_report`), and a calibrated model checked against tests
it was not fitted to (`_predict`)."""
