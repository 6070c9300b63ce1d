"""DDPG on Hopper, discount factor 0.99 / 0.9 / 0.8 (the paper's Figs. 11-12).

python experiments/ddpg_gamma/run.py --budget smoke|cpu|paper
"""

import os
import sys

from experiments.runner.experiment import main

if __name__ == "__main__":
    sys.exit(main(os.path.dirname(os.path.abspath(__file__))))
