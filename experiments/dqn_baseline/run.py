"""DQN on Breakout, baseline: reward, episode length and loss (the paper's Fig. 3).

python experiments/dqn_baseline/run.py --budget smoke|cpu|paper
"""

import os
import sys

from experiments.runner.experiment import main

if __name__ == "__main__":
    sys.exit(main(os.path.dirname(os.path.abspath(__file__))))
