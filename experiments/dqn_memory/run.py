"""DQN on Breakout, replay memory size (the paper's Figs. 6-7).

python experiments/dqn_memory/run.py --budget smoke|cpu|paper
"""

import os
import sys

from experiments.runner.experiment import main

if __name__ == "__main__":
    sys.exit(main(os.path.dirname(os.path.abspath(__file__))))
