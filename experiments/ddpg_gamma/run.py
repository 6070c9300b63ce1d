"""DDPG on Hopper, discount factor 0.99 / 0.9 / 0.8 (the paper's Figs. 11-12).

python experiments/ddpg_gamma/run.py --budget smoke|cpu|paper
"""

import os
import sys

# experiments/ is not installed: its runner is found from the repository root.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))

from experiments.runner.experiment import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main(os.path.dirname(os.path.abspath(__file__))))
