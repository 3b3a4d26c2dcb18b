"""The community's cardiac elastodynamics benchmark (Aróstica, Nolte et al., *A software
benchmark for cardiac elastodynamics*, CMAME 435 (2025) 117485), the parts that need no
solver: its prescribed active stress and cavity pressure laws (:mod:`.laws`) and the nine
codes' published curves with their consensus (:mod:`.reference`). See docs: elastodynamics.
"""
