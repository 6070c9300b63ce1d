"""DQN on Breakout, exploration steps 800k / 600k (the paper's Figs. 8-9).

python experiments/dqn_exploration/run.py --budget smoke|cpu|paper
"""

import os
import sys

from experiments.runner.experiment import main

if __name__ == "__main__":
    sys.exit(main(os.path.dirname(os.path.abspath(__file__))))
