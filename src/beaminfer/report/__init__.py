"""Reports: the run report of ``beaminfer run`` (:mod:`beaminfer.report.html`, one offline
HTML file and its PNG figures, read from the run's products) and the validation report."""
