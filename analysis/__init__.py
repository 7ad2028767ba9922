"""Reading what LIGGGHTS wrote, the trap model, fits, figures and scenes."""
