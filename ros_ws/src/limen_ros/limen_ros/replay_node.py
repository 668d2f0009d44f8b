def main():
    print("replay")
