"""DQN on Breakout, exploration steps 800k / 600k (the paper's Figs. 8-9).

python experiments/dqn_exploration/run.py --budget smoke|cpu|paper
"""

import os
import sys

# experiments/ is not installed: its runner is found from the repository root.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))

from experiments.runner.experiment import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main(os.path.dirname(os.path.abspath(__file__))))
